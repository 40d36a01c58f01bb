// Batch skinning throughput (million vertices per second, `items_per_second`) for every method, float,
// 4 influences, positions and positions + normals, at 10k, 100k and 1M vertices, 1 and 2 threads, with
// two baselines measured in the same run:
//   - a STREAM-like triad a[i] = b[i] + s c[i] over float arrays whose total size equals the kernel's
//     working set, giving the sustained bandwidth and so the bound bytes-per-vertex imply:
//       positions + normals: 72 B/vertex = 12 in + 12 out (positions) + 12 in + 12 out (normals)
//                            + 4 x 2 (uint16 indices) + 4 x 4 (float weights);
//       positions only:      48 B/vertex = 12 + 12 + 8 + 16;
//     (both count what is read and written once, as STREAM does, without write-allocate traffic);
//   - a straightforward scalar LBS loop built without vectorisation (skinning_scalar_baseline.cc).
// Counters: `x_scalar` = throughput / scalar loop's (same size and streams, one thread), `of_bound` =
// throughput / bandwidth bound (same size, same thread count), `x_lbs` (DQS, CoR, blend) = / LBS's,
// `x_dqs` (CoR) = / DQS's, `x_1thread` (2 threads) = / the same kernel on one thread, `x_scaled` (rigid
// palette) = / the same kernel on the scaled palette (the gain of skipping the stretch). Every ratio is
// paired: each iteration times the kernel and then its baselines (BM_Kernel), so that the load of a
// shared machine, which drifts over seconds, cancels. A summary table of medians is printed at the end.
//
// Four palettes: `scaled` (16 of the 64 joints non-uniformly scaled, so that DQS / CoR / blend carry the
// stretch blend) and `rigid` (the same joints unscaled: every stretch is the identity and the kernels
// skip the stretch blend), each with posed rotations (every joint within 50° of a common rotation, as in
// every frame of the sample glTF animations: SkinningPalette::direct_rigid_blend(), so that the float
// kernels blend dual quaternions directly) and, as `scaled-randrot` / `rigid-randrot`, with rotations
// drawn at random per joint (pairs more than 180° apart: the kernels align signs to each vertex's
// pivot). Runs other than `scaled` cover DQS, CoR and blend on one thread, their LBS and DQS baselines
// on the same palette.
//
//   skinning_bench --benchmark_repetitions=5 --benchmark_min_time=0.2
//   RIGSOLVE_SKINNING_ISA=avx2 skinning_bench  # force a kernel path (baseline, avx2, avx512)
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "rigsolve/rig/transform.h"
#include "rigsolve/skin/skinning_job.h"
#include "skinning_scalar_baseline.h"

namespace rigsolve::bench {
namespace {

constexpr int kInfluences = 4;
constexpr int kJoints = 64;
constexpr size_t kSizes[] = {10'000, 100'000, 1'000'000};
constexpr SkinningMethod kMethods[] = {SkinningMethod::kLbs, SkinningMethod::kDqs, SkinningMethod::kCor,
                                       SkinningMethod::kBlend};

size_t BytesPerVertex(bool normals) { return normals ? 72 : 48; }

// One mesh per size, made once: packed V x 3 arrays, V x 4 influences.
struct Mesh {
  size_t n = 0;
  std::vector<float> pos, nrm, cen, opos, onrm;
  std::vector<uint16_t> idx;
  std::vector<float> w, blend;
};

Mesh& GetMesh(size_t n) {
  static std::map<size_t, std::unique_ptr<Mesh>> meshes;
  auto& m = meshes[n];
  if (m) return *m;
  m = std::make_unique<Mesh>();
  m->n = n;
  std::mt19937 rng(42);
  std::uniform_real_distribution<float> u(-1, 1), pos01(0.05f, 1);
  std::uniform_int_distribution<int> joint(0, kJoints - 1);
  m->pos.resize(3 * n);
  m->nrm.resize(3 * n);
  m->cen.resize(3 * n);
  m->opos.assign(3 * n, 0);
  m->onrm.assign(3 * n, 0);
  m->idx.resize(kInfluences * n);
  m->w.resize(kInfluences * n);
  m->blend.resize(n);
  for (size_t v = 0; v < n; ++v) {
    float len = 0;
    for (int c = 0; c < 3; ++c) {
      m->pos[3 * v + c] = u(rng);
      m->nrm[3 * v + c] = u(rng) + 0.01f;
      len += m->nrm[3 * v + c] * m->nrm[3 * v + c];
      m->cen[3 * v + c] = m->pos[3 * v + c] * 0.9f;
    }
    for (int c = 0; c < 3; ++c) m->nrm[3 * v + c] /= std::sqrt(len);
    // Neighbouring joints, as on a real mesh (the palette stays in L1 either way: 64 joints).
    const int base = joint(rng);
    float sum = 0;
    for (int i = 0; i < kInfluences; ++i) {
      m->idx[kInfluences * v + i] = static_cast<uint16_t>((base + i) % kJoints);
      m->w[kInfluences * v + i] = pos01(rng);
      sum += m->w[kInfluences * v + i];
    }
    for (int i = 0; i < kInfluences; ++i) m->w[kInfluences * v + i] /= sum;
    m->blend[v] = 0.5f * (u(rng) + 1);
  }
  return *m;
}

// Palettes: bit 0 rigid (else 16 joints scaled), bit 1 random rotations (else posed).
constexpr int kScaled = 0, kRigid = 1, kRandomRotations = 2;
bool IsRigid(int palette) { return (palette & kRigid) != 0; }

std::vector<Affine3<double>> Skinning(int palette) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1), s(0.8, 1.2), angle(0, 50 * 3.14159265358979 / 180);
  const Eigen::Quaterniond common(Eigen::AngleAxisd(0.6, Eigen::Vector3d(1, 2, 3).normalized()));
  std::vector<Affine3<double>> out(kJoints);
  for (int j = 0; j < kJoints; ++j) {
    Transform<double> t;
    t.translation = Eigen::Vector3d(u(rng), u(rng), u(rng));
    const Eigen::Quaterniond random = Eigen::Quaterniond(1 + u(rng), u(rng), u(rng), u(rng)).normalized();
    const Eigen::Vector3d axis = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
    const Eigen::Quaterniond posed = common * Eigen::Quaterniond(Eigen::AngleAxisd(angle(rng), axis));
    t.rotation = (palette & kRandomRotations) ? random : posed;  // both drawn either way: the same motions
    if (j % 4 == 0) {
      const Eigen::Vector3d scale(s(rng), s(rng), s(rng));
      if (!IsRigid(palette)) t.scale = scale;
    }
    out[j] = t.ToAffine();
  }
  return out;
}

const SkinningPaletteF& Palette(int palette) {
  auto make = [](int which) {
    SkinningPaletteF p(kJoints);
    if (!p.Update(Skinning(which)).ok()) std::abort();
    // The palettes are what their names say (direct_rigid_blend() decides the kernels' rigid blend).
    if (p.direct_rigid_blend() != !(which & kRandomRotations) || p.identity_stretch() != IsRigid(which)) std::abort();
    return p;
  };
  static const SkinningPaletteF palettes[4] = {make(0), make(1), make(2), make(3)};
  return palettes[palette];
}

const char* PaletteName(int palette) {
  static const char* names[4] = {"scaled", "rigid", "scaled-randrot", "rigid-randrot"};
  return names[palette];
}

ThreadPool& Pool() {
  static ThreadPool pool(2);
  return pool;
}

// Paired ratios of every repetition, keyed by configuration, for the summary.
std::map<std::string, std::vector<double>>& Measured() {
  static std::map<std::string, std::vector<double>> m;
  return m;
}
double Median(const std::string& key) {
  auto it = Measured().find(key);
  if (it == Measured().end() || it->second.empty()) return 0;
  std::vector<double> v = it->second;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

std::string Key(const std::string& what, int palette, size_t n, bool normals, int threads) {
  return what + "/" + PaletteName(palette) + "/" + std::to_string(n) + (normals ? "/pos+nrm" : "/pos") + "/t" +
         std::to_string(threads);
}

std::string Label(size_t n) {
  return n >= 1'000'000 ? std::to_string(n / 1'000'000) + "M" : std::to_string(n / 1000) + "k";
}

// Seconds for one call of f, measured on the second of two back-to-back calls (so that every timed call
// finds its data as warm as a loop of calls would).
template <typename F>
double TimeWarm(F&& f) {
  f();
  const auto t0 = std::chrono::steady_clock::now();
  f();
  benchmark::ClobberMemory();
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// STREAM triad a = b + 3 c over 3 float arrays of `footprint` bytes in all, on 1 or 2 threads.
struct Triad {
  std::vector<float> a, b, c;
  void Run(int threads) {
    const size_t n = a.size();
    auto part = [&](size_t lo, size_t hi) {
      float* __restrict pa = a.data();
      const float* __restrict pb = b.data();
      const float* __restrict pc = c.data();
      for (size_t i = lo; i < hi; ++i) pa[i] = pb[i] + 3.0f * pc[i];
    };
    if (threads == 1) {
      part(0, n);
    } else {
      Pool().ParallelFor(threads, [&](int t) { part(n * t / threads, n * (t + 1) / threads); });
    }
  }
  double Bytes() const { return 12.0 * static_cast<double>(a.size()); }
};
Triad& GetTriad(size_t footprint_bytes) {
  static std::map<size_t, std::unique_ptr<Triad>> triads;
  auto& t = triads[footprint_bytes];
  if (!t) {
    t = std::make_unique<Triad>();
    const size_t n = footprint_bytes / 12;
    t->a.assign(n, 0);
    t->b.assign(n, 1);
    t->c.assign(n, 2);
  }
  return *t;
}

// The main-memory triad, for reference: 1.5 GB of arrays, far past any cache.
void BM_TriadMainMemory(benchmark::State& state) {
  Triad& t = GetTriad(1'500'000'000);
  for (auto _ : state) {
    t.Run(1);
    benchmark::ClobberMemory();
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * t.Bytes()));
}

SkinningJobF MakeJob(SkinningMethod method, int palette, Mesh& m, bool normals) {
  const size_t n = m.n;
  SkinningJobF job;
  job.method = method;
  job.influences = kInfluences;
  job.palette = &Palette(palette);
  job.begin = 0;
  job.end = n;
  job.in_positions = Vec3Stream<const float>::Packed(m.pos.data(), n);
  job.out_positions = Vec3Stream<float>::Packed(m.opos.data(), n);
  if (normals) {
    job.in_normals = Vec3Stream<const float>::Packed(m.nrm.data(), n);
    job.out_normals = Vec3Stream<float>::Packed(m.onrm.data(), n);
  }
  job.joint_indices = {m.idx.data(), n, kInfluences * sizeof(uint16_t)};
  job.joint_weights = {m.w.data(), n, kInfluences * sizeof(float)};
  job.cor_centres = Vec3Stream<const float>::Packed(m.cen.data(), n);
  job.blend_factors = {m.blend.data(), n, sizeof(float)};
  return job;
}

// One configuration. Every iteration times (warm, see TimeWarm) the kernel and, right after it, each
// baseline it is compared with: the scalar loop, the triad of the same footprint and thread count, LBS
// (for DQS, CoR, blend), DQS (for CoR), the same kernel on one thread (for 2 threads). Ratios are sums
// of the baseline's times over the kernel's: paired this way they survive the load that other builds
// put on a shared machine, which drifts over seconds and skews separately run benchmarks.
// items_per_second is the kernel's own rate (manual time).
void BM_Kernel(benchmark::State& state, SkinningMethod method, int palette, size_t n, bool normals, int threads) {
  Mesh& m = GetMesh(n);
  Triad& triad = GetTriad(n * BytesPerVertex(normals));
  std::vector<float> pal(12 * kJoints);
  const float* linear = Palette(palette).linear_data();
  for (int j = 0; j < kJoints; ++j) std::memcpy(&pal[12 * j], linear + 16 * j, 12 * sizeof(float));
  const bool rigid = IsRigid(palette);
  const SkinningJobF job = MakeJob(method, palette, m, normals);
  const SkinningJobF lbs = MakeJob(SkinningMethod::kLbs, palette, m, normals);
  const SkinningJobF dqs = MakeJob(SkinningMethod::kDqs, palette, m, normals);
  // Rigid runs: the same kernel on the scaled palette of the same rotations (the full stretch blend).
  const SkinningJobF scaled = MakeJob(method, palette & ~kRigid, m, normals);
  if (!job.Validate().ok()) {
    state.SkipWithError(job.Validate().ToString().c_str());
    return;
  }
  auto run = [&](const SkinningJobF& j, int t) {
    const Status s = t == 1 ? j.Run() : RunParallel(j, &Pool(), t);
    benchmark::DoNotOptimize(s.ok());
  };
  double t_kernel = 0, t_scalar = 0, t_triad = 0, t_lbs = 0, t_dqs = 0, t_one = 0, t_scaled = 0;
  for (auto _ : state) {
    const double tk = TimeWarm([&] { run(job, threads); });
    state.SetIterationTime(tk);
    t_kernel += tk;
    t_scalar += TimeWarm([&] {
      ScalarLbs(pal.data(), m.pos.data(), normals ? m.nrm.data() : nullptr, m.idx.data(), m.w.data(), kInfluences, n,
                m.opos.data(), normals ? m.onrm.data() : nullptr);
    });
    t_triad += TimeWarm([&] { triad.Run(threads); });
    if (method != SkinningMethod::kLbs) t_lbs += TimeWarm([&] { run(lbs, threads); });
    if (method == SkinningMethod::kCor) t_dqs += TimeWarm([&] { run(dqs, threads); });
    if (threads > 1) t_one += TimeWarm([&] { run(job, 1); });
    if (rigid) t_scaled += TimeWarm([&] { run(scaled, threads); });
  }
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations()) * static_cast<int64_t>(n));
  const double iters = static_cast<double>(state.iterations());
  const double vps = iters * static_cast<double>(n) / t_kernel;
  const double bound = (iters * triad.Bytes() / t_triad) / static_cast<double>(BytesPerVertex(normals));
  const std::string name = SkinningMethodName(method);
  auto record = [&](const char* what, double value) {
    state.counters[what] = value;
    Measured()[Key(name + ":" + what, palette, n, normals, threads)].push_back(value);
  };
  record("Mverts/s", vps * 1e-6);
  record("scalar_Mverts/s", iters * static_cast<double>(n) / t_scalar * 1e-6);
  record("bound_Mverts/s", bound * 1e-6);
  record("x_scalar", t_scalar / t_kernel);
  record("of_bound", vps / bound);
  if (method != SkinningMethod::kLbs) record("x_lbs", t_lbs / t_kernel);
  if (method == SkinningMethod::kCor) record("x_dqs", t_dqs / t_kernel);
  if (threads > 1) record("x_1thread", t_one / t_kernel);
  if (rigid) record("x_scaled", t_scaled / t_kernel);
}

void Register() {
  for (size_t n : kSizes) {
    for (bool normals : {true, false}) {
      std::string suffix = "/";  // (appended: g++ 12 warns falsely on "literal" + std::string)
      suffix += Label(n);
      suffix += normals ? "/pos+nrm" : "/pos";
      for (int t : {1, 2}) {
        for (SkinningMethod method : kMethods) {
          benchmark::RegisterBenchmark(
              (std::string(SkinningMethodName(method)) + suffix + "/threads:" + std::to_string(t)).c_str(),
              BM_Kernel, method, kScaled, n, normals, t)
              ->UseManualTime();
        }
      }
      for (int palette : {kRigid, kScaled | kRandomRotations, kRigid | kRandomRotations}) {
        for (SkinningMethod method : kMethods) {
          if (method == SkinningMethod::kLbs) continue;  // LBS does not read the rigid entries
          benchmark::RegisterBenchmark(
              (std::string(SkinningMethodName(method)) + "/" + PaletteName(palette) + suffix + "/threads:1").c_str(),
              BM_Kernel, method, palette, n, normals, 1)
              ->UseManualTime();
        }
      }
    }
  }
  benchmark::RegisterBenchmark("triad/main_memory_1.5GB/threads:1", BM_TriadMainMemory)->UseRealTime()->Iterations(5);
}

std::string Cell(double v) {
  if (v == 0) return "";
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.2f", v);
  return buf;
}

void PrintSummary() {
  std::printf("\nMedians over repetitions (Mverts/s; every ratio paired with its baseline in the same iterations):\n");
  std::printf("| method | palette | streams | vertices | threads | Mverts/s | scalar Mverts/s | x scalar "
              "| bound Mverts/s | of bound | x LBS | x DQS | x 1 thread | x scaled |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (bool normals : {true, false}) {
    for (int palette = 0; palette < 4; ++palette) {
      for (SkinningMethod method : kMethods) {
        for (size_t n : kSizes) {
          for (int t : {1, 2}) {
            const std::string name = SkinningMethodName(method);
            auto med = [&](const char* what) { return Median(Key(name + ":" + what, palette, n, normals, t)); };
            if (med("Mverts/s") == 0) continue;
            std::printf("| %s | %s | %s | %s | %d | %.0f | %.0f | %.2f | %.0f | %.2f | %s | %s | %s | %s |\n",
                        name.c_str(), PaletteName(palette), normals ? "pos+nrm" : "pos", Label(n).c_str(), t,
                        med("Mverts/s"), med("scalar_Mverts/s"), med("x_scalar"), med("bound_Mverts/s"),
                        med("of_bound"), Cell(med("x_lbs")).c_str(), Cell(med("x_dqs")).c_str(),
                        Cell(med("x_1thread")).c_str(), Cell(med("x_scaled")).c_str());
          }
        }
      }
    }
  }
  std::printf("\nbytes per vertex: pos+nrm 72 (12+12 positions in/out, 12+12 normals in/out, 8 indices, 16 weights),"
              " pos 48\nkernel path: %s\n", internal::SkinningIsaName(internal::ActiveIsa()));
}

}  // namespace
}  // namespace rigsolve::bench

int main(int argc, char** argv) {
  // RIGSOLVE_SKINNING_ISA=baseline|avx2|avx512 forces a kernel path (default: the best this CPU runs).
  if (const char* isa = std::getenv("RIGSOLVE_SKINNING_ISA")) {
    using rigsolve::internal::SkinningIsa;
    for (SkinningIsa i : {SkinningIsa::kBaseline, SkinningIsa::kAvx2, SkinningIsa::kAvx512}) {
      if (std::strcmp(isa, rigsolve::internal::SkinningIsaName(i)) == 0 && !rigsolve::internal::SetIsaOverride(i)) {
        std::fprintf(stderr, "path %s is not supported here\n", isa);
        return 1;
      }
    }
  }
  rigsolve::bench::Register();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  rigsolve::bench::PrintSummary();
  return 0;
}
