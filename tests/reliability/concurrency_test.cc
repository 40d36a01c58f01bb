// Concurrency (issue 8): IK solves, batch skinning, weight initialisation and glTF reads run from
// several threads on separate objects (sharing only read-only inputs: the rig, the palette, the
// skeleton, the file bytes) give results bit for bit equal to the single-threaded run, and fixed seeds
// give the same results run after run. The `tsan` preset runs this suite (Concurrency*) under
// ThreadSanitizer together with skin_test's SkinningJob* tests.
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <thread>
#include <vector>

#include "common/test_rigs.h"
#include "common/test_weights.h"
#include "ik/ik_chains.h"
#include "io/gltf_builder.h"
#include "rigsolve/io/gltf.h"
#include "rigsolve/skin/skinning_job.h"
#include "rigsolve/skin/weight_init.h"

namespace rigsolve {
namespace {

constexpr int kThreads = 4;

// Runs body(t) on kThreads threads at once, t = 0 .. kThreads - 1.
template <typename F>
void OnThreads(const F& body) {
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) threads.emplace_back([&body, t] { body(t); });
  for (std::thread& th : threads) th.join();
}

template <typename T>
bool BitEqual(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0);
}

// A pose's numbers, for bitwise comparison.
std::vector<double> PoseBits(const Pose& pose) {
  std::vector<double> out;
  for (const Transform<double>& t : pose.local) {
    out.insert(out.end(), t.translation.data(), t.translation.data() + 3);
    out.insert(out.end(), t.rotation.coeffs().data(), t.rotation.coeffs().data() + 4);
    out.insert(out.end(), t.scale.data(), t.scale.data() + 3);
  }
  return out;
}

// ---- IK -----------------------------------------------------------------------------------------

struct IkProblem {
  std::vector<IkTarget> targets;
};

// Solves problems[i] for every i with index % stride == offset on one solver of its own, from the rest
// pose, with seeded restarts and iteration budgets only (a time budget would make results depend on
// the machine). Returns each solved pose's bits and status, by problem index.
void SolveSome(const testing::IkChain& chain, const std::vector<IkProblem>& problems, int offset, int stride,
               std::vector<std::vector<double>>* poses, std::vector<IkStatus>* statuses) {
  IkSolverOptions options;
  options.start = IkStart::kRest;
  options.max_restarts = 3;
  options.max_iterations = 200;
  options.seed = 42;
  Result<IkSolver> solver = IkSolver::Create(*chain.rig, problems[0].targets, options);
  ASSERT_TRUE(solver.ok()) << solver.status().message();
  IkReport report;
  for (size_t i = offset; i < problems.size(); i += stride) {
    Pose pose = RestPose(*chain.skeleton);
    solver->Solve(problems[i].targets, &pose, &report);
    (*poses)[i] = PoseBits(pose);
    (*statuses)[i] = report.status;
  }
}

TEST(Concurrency, IkSolversPerThreadMatchSingleThreadedBitForBit) {
  for (auto make : {testing::MakeHumanArm, testing::MakePandaArm}) {
    const std::unique_ptr<testing::IkChain> chain = make();
    ASSERT_TRUE(chain);
    SCOPED_TRACE(chain->name);
    std::mt19937 rng(7);
    std::vector<IkProblem> problems;
    for (int i = 0; i < 24; ++i) {
      const Pose goal = testing::PoseOf(*chain->rig, testing::RandomParamsWithinLimits(*chain->rig, rng));
      problems.push_back({testing::TipTargets(*chain, goal, testing::ProtocolTargets::kPose)});
    }
    const size_t n = problems.size();
    std::vector<std::vector<double>> single(n), again(n), threaded(n);
    std::vector<IkStatus> single_status(n), again_status(n), threaded_status(n);
    SolveSome(*chain, problems, 0, 1, &single, &single_status);
    SolveSome(*chain, problems, 0, 1, &again, &again_status);  // determinism for a fixed seed
    OnThreads([&](int t) { SolveSome(*chain, problems, t, kThreads, &threaded, &threaded_status); });
    int converged = 0;
    for (size_t i = 0; i < n; ++i) {
      EXPECT_TRUE(BitEqual(single[i], again[i])) << "problem " << i << " differs between two runs";
      EXPECT_TRUE(BitEqual(single[i], threaded[i])) << "problem " << i << " differs on threads";
      EXPECT_EQ(single_status[i], threaded_status[i]);
      converged += single_status[i] == IkStatus::kConverged;
    }
    EXPECT_GT(converged, static_cast<int>(n) / 2);  // the problems are real ones
  }
}

// ---- Batch skinning -----------------------------------------------------------------------------

struct SkinFixture {
  Skeleton skeleton = testing::Chain(4, 0.5);
  testing::Tube tube = testing::MakeTube(2.0, 0.2, 40, 32, true);
  SkinWeights weights;
  std::vector<float> rest, rest_normals;
  SkinningPaletteF palette;

  SkinFixture() {
    weights = testing::ChainWeights(tube.positions, 4, 0.5).TopK(4);
    const int v = static_cast<int>(tube.positions.rows());
    for (int i = 0; i < v; ++i) {
      for (int c = 0; c < 3; ++c) {
        rest.push_back(static_cast<float>(tube.positions(i, c)));
        rest_normals.push_back(static_cast<float>(tube.normals(i, c)));
      }
    }
    std::mt19937 rng(3);
    Pose pose = RestPose(skeleton);
    for (int j = 1; j < skeleton.num_joints(); ++j) pose.local[j].rotation = testing::RandomRotation(rng);
    const std::vector<Affine3<double>> skinning = testing::SkinningFor(skeleton, pose);
    palette = SkinningPaletteF(skeleton.num_joints());
    EXPECT_TRUE(palette.Update(std::span<const Affine3<double>>(skinning)).ok());
  }
  int num_vertices() const { return static_cast<int>(tube.positions.rows()); }

  SkinningJobF Job(SkinningMethod method, std::vector<float>* out, std::vector<float>* out_normals) const {
    const size_t v = num_vertices();
    out->assign(3 * v, 0.f);
    out_normals->assign(3 * v, 0.f);
    SkinningJobF job;
    job.method = method;
    job.influences = 4;
    job.palette = &palette;
    job.begin = 0;
    job.end = v;
    job.in_positions = Vec3Stream<const float>::Packed(rest.data(), v);
    job.in_normals = Vec3Stream<const float>::Packed(rest_normals.data(), v);
    job.joint_indices = {weights.joints.data(), v, 4 * sizeof(uint16_t)};
    job.joint_weights = {weights.weights.data(), v, 4 * sizeof(float)};
    job.out_positions = Vec3Stream<float>::Packed(out->data(), v);
    job.out_normals = Vec3Stream<float>::Packed(out_normals->data(), v);
    return job;
  }
};

constexpr SkinningMethod kMethods[] = {SkinningMethod::kLbs, SkinningMethod::kDqs};

TEST(Concurrency, SkinningJobsOnThreadsShareAPaletteAndMatchBitForBit) {
  const SkinFixture f;
  for (SkinningMethod method : kMethods) {
    SCOPED_TRACE(SkinningMethodName(method));
    std::vector<float> ref, ref_n;
    ASSERT_TRUE(f.Job(method, &ref, &ref_n).Run().ok());
    std::vector<std::vector<float>> out(kThreads), out_n(kThreads);
    std::vector<Status> status(kThreads);
    // Every thread skins the whole mesh into its own buffers, reading the shared palette and inputs.
    OnThreads([&](int t) {
      for (int repeat = 0; repeat < 5; ++repeat) status[t] = f.Job(method, &out[t], &out_n[t]).Run();
    });
    for (int t = 0; t < kThreads; ++t) {
      EXPECT_TRUE(status[t].ok()) << status[t].message();
      EXPECT_TRUE(BitEqual(out[t], ref)) << "thread " << t;
      EXPECT_TRUE(BitEqual(out_n[t], ref_n)) << "thread " << t;
    }
  }
}

TEST(Concurrency, RunParallelOnOwnAndSharedPoolsMatchesRun) {
  const SkinFixture f;
  std::vector<float> ref, ref_n;
  ASSERT_TRUE(f.Job(SkinningMethod::kDqs, &ref, &ref_n).Run().ok());
  // Threads with a pool each, and threads calling one shared pool at once (ParallelFor calls on one
  // pool run one after the other).
  ThreadPool shared(3);
  std::vector<std::vector<float>> own(kThreads), own_n(kThreads), via_shared(kThreads), via_shared_n(kThreads);
  std::vector<Status> own_status(kThreads), shared_status(kThreads);
  OnThreads([&](int t) {
    ThreadPool pool(3);
    own_status[t] = RunParallel(f.Job(SkinningMethod::kDqs, &own[t], &own_n[t]), &pool, 3);
    shared_status[t] = RunParallel(f.Job(SkinningMethod::kDqs, &via_shared[t], &via_shared_n[t]), &shared, 3);
  });
  for (int t = 0; t < kThreads; ++t) {
    EXPECT_TRUE(own_status[t].ok() && shared_status[t].ok());
    EXPECT_TRUE(BitEqual(own[t], ref) && BitEqual(own_n[t], ref_n)) << "thread " << t;
    EXPECT_TRUE(BitEqual(via_shared[t], ref) && BitEqual(via_shared_n[t], ref_n)) << "thread " << t;
  }
}

// ---- Weight initialisation ----------------------------------------------------------------------

TEST(Concurrency, WeightInitOnThreadsMatchesSingleThreaded) {
  const Skeleton skeleton = testing::Chain(4, 0.5);
  const testing::Tube tube = testing::MakeTube(2.0, 0.2, 12, 12, true);
  for (WeightInitMethod method : {WeightInitMethod::kNearest, WeightInitMethod::kBlend, WeightInitMethod::kHeat}) {
    SCOPED_TRACE(WeightInitMethodName(method));
    WeightInitOptions options;
    options.method = method;
    Result<SkinWeights> ref = InitializeSkinWeights(skeleton, {}, tube.positions, tube.triangles, options);
    ASSERT_TRUE(ref.ok()) << ref.status().message();
    std::vector<SkinWeights> out(kThreads);
    OnThreads([&](int t) {
      Result<SkinWeights> w = InitializeSkinWeights(skeleton, {}, tube.positions, tube.triangles, options);
      if (w.ok()) out[t] = std::move(w).value();
    });
    for (int t = 0; t < kThreads; ++t) {
      EXPECT_EQ(out[t].influences, ref->influences);
      EXPECT_TRUE(BitEqual(out[t].joints, ref->joints)) << "thread " << t;
      EXPECT_TRUE(BitEqual(out[t].weights, ref->weights)) << "thread " << t;
    }
  }
}

// ---- glTF reads ---------------------------------------------------------------------------------

// What a read produced, as numbers: every skeleton's rest transforms and inverse binds, every
// primitive's positions, indices and weights, every animation's keys.
std::vector<double> DocumentBits(const GltfDocument& doc) {
  std::vector<double> out;
  for (const Skin& s : doc.skins) {
    for (int j = 0; j < s.skeleton.num_joints(); ++j) {
      const Transform<double>& t = s.skeleton.rest_local(j);
      out.insert(out.end(), t.translation.data(), t.translation.data() + 3);
      out.insert(out.end(), t.rotation.coeffs().data(), t.rotation.coeffs().data() + 4);
      const auto& m = s.skeleton.inverse_bind(j).matrix();
      out.insert(out.end(), m.data(), m.data() + m.size());
      out.push_back(s.skeleton.parent(j));
    }
  }
  for (const Mesh& m : doc.meshes) {
    for (const MeshPrimitive& p : m.primitives) {
      out.insert(out.end(), p.positions.data(), p.positions.data() + p.positions.size());
      out.insert(out.end(), p.indices.begin(), p.indices.end());
      out.insert(out.end(), p.weights.weights.begin(), p.weights.weights.end());
      out.insert(out.end(), p.weights.joints.begin(), p.weights.joints.end());
    }
  }
  for (const Animation& a : doc.animations) {
    for (const AnimationChannel& c : a.channels) {
      out.insert(out.end(), c.times.begin(), c.times.end());
      for (const Eigen::Vector4d& v : c.values) out.insert(out.end(), v.data(), v.data() + 4);
    }
  }
  out.push_back(static_cast<double>(doc.diagnostics.size()));
  return out;
}

TEST(Concurrency, GltfReadsOnThreadsMatchSingleThreaded) {
  std::vector<std::vector<uint8_t>> files = {testing::SkinnedTriangle().Glb(), testing::SkinnedTriangle().GltfBytes()};
  const std::filesystem::path sample = std::filesystem::path(RIGSOLVE_GLTF_SAMPLES) / "RiggedFigure/glTF-Binary/RiggedFigure.glb";
  if (std::filesystem::exists(sample)) {
    std::ifstream in(sample, std::ios::binary);
    files.emplace_back(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  } else {
    std::cout << "[ SKIPPED  ] " << sample << " not found; generated files only\n";
  }
  for (size_t f = 0; f < files.size(); ++f) {
    SCOPED_TRACE(f);
    Result<GltfDocument> ref = ReadGltfFromMemory(files[f], "");
    ASSERT_TRUE(ref.ok()) << ref.status().message();
    const std::vector<double> ref_bits = DocumentBits(*ref);
    std::vector<std::vector<double>> bits(kThreads);
    OnThreads([&](int t) {
      for (int repeat = 0; repeat < 3; ++repeat) {
        Result<GltfDocument> doc = ReadGltfFromMemory(files[f], "");
        bits[t] = doc.ok() ? DocumentBits(*doc) : std::vector<double>{};
      }
    });
    for (int t = 0; t < kThreads; ++t) EXPECT_TRUE(BitEqual(bits[t], ref_bits)) << "thread " << t;
  }
}

}  // namespace
}  // namespace rigsolve
