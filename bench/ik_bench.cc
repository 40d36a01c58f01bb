// Inverse kinematics convergence and speed (issue 4), TRAC-IK's protocol: per chain, N random joint
// configurations drawn uniformly within the limits (fixed seeds), forward kinematics gives the targets,
// every solver starts from mid-range, success = position error < 1e-5 m and orientation error < 1e-4 rad
// and every joint within its limits, under a 5 ms wall-clock budget per problem (random restarts
// allowed). Reported per chain and target kind: success rate, median / p95 / max solve time, mean
// iterations. IkSolver runs on each backend: "builtin (rigsolve LM)" is IkBackend::kBuiltin (the
// default, rigsolve's projected Levenberg-Marquardt; also under an iteration budget instead of the
// clock), "ceres (ceres::Problem)" is IkBackend::kCeres (Ceres' own solver on the same problem); CCD and
// FABRIK (ik/ccd.h, ik/fabrik.h) on the same problems as baselines. The last column is each row's median
// time over the builtin row's. Plus the humanoid warm-started along a smooth path (the per-frame use, on
// the builtin backend) and Google Benchmark's own timing of single solves (builtin).
//
//   ik_bench [--benchmark_filter=...]     # RIGSOLVE_IK_BENCH_PROBLEMS=N (default 1000) problems per row
//
// Prints Google Benchmark's table (counters per row), then the Markdown table of docs/benchmarks.md.
//
// KDL. When orocos_kdl is found at configure time (liborocos-kdl-dev; RIGSOLVE_HAVE_KDL), the serial
// chains (not the humanoid, a tree with an aim) are converted to KDL::Chain (one revolute joint per
// hinge and per Euler axis, fixed frames folded into the segments' tips, the effector offset last) and
// KDL's ChainIkSolverPos_LMA (pose targets with unit weights on all 6 rows, position targets with the
// rotation rows weighted 0; eps 1e-6, at most 500 iterations) and ChainIkSolverPos_NR_JL (pose targets
// only: its pseudo-inverse velocity solver takes the full twist; joint limits from the rig; eps 1e-6,
// at most 1000 iterations) solve the same problems from the same mid-range start, once each (no
// restarts, no clock). Their answers are judged exactly like ours: converted back to a Pose and measured
// by EvaluateTargets and PoseWithinLimits. The table's last column is the ratio of medians.
#include <benchmark/benchmark.h>

#include <chrono>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <string>
#include <vector>

#include "ik/ik_chains.h"
#include "rigsolve/ik/ccd.h"
#include "rigsolve/ik/fabrik.h"

#ifdef RIGSOLVE_HAVE_KDL
#include <kdl/chain.hpp>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainiksolverpos_lma.hpp>
#include <kdl/chainiksolverpos_nr_jl.hpp>
#include <kdl/chainiksolvervel_pinv.hpp>
#endif

namespace rigsolve {
namespace {

using testing::ProtocolTargets;

constexpr double kBudgetUs = 5000;

int NumProblems() {
  const char* n = std::getenv("RIGSOLVE_IK_BENCH_PROBLEMS");
  return n ? std::max(1, std::atoi(n)) : 1000;
}

// One chain with its problems (targets and the goal configurations), generated once.
struct Suite {
  std::string name;
  const IkRig* rig = nullptr;
  std::vector<std::vector<IkTarget>> pose, position;
};

struct Row {
  std::string chain, targets, solver;
  int problems = 0, successes = 0;
  double median = 0, p95 = 0, max = 0, mean_iterations = 0;
};
std::vector<Row> g_rows;
std::string g_warm;  // the warm-started humanoid's line

std::unique_ptr<testing::IkChain> g_arm, g_panda, g_tail;
std::unique_ptr<testing::Humanoid> g_humanoid;
std::vector<Suite> g_suites;

template <typename MakeTargets>
void Generate(Suite* s, MakeTargets make, uint32_t seed) {
  std::mt19937 rng(seed);
  for (int i = 0; i < NumProblems(); ++i) {
    const Pose goal = testing::PoseOf(*s->rig, testing::RandomParamsWithinLimits(*s->rig, rng));
    s->pose.push_back(make(goal, ProtocolTargets::kPose));
    s->position.push_back(make(goal, ProtocolTargets::kPosition));
  }
}

void BuildSuites() {
  g_arm = testing::MakeHumanArm();
  g_panda = testing::MakePandaArm();
  g_tail = testing::MakeTail();
  uint32_t seed = 1;
  for (const testing::IkChain* c : {g_arm.get(), g_panda.get(), g_tail.get()}) {
    Suite s{c->name, c->rig.get(), {}, {}};
    Generate(&s, [&](const Pose& g, ProtocolTargets k) { return testing::TipTargets(*c, g, k); }, seed++);
    g_suites.push_back(std::move(s));
  }
  std::string why;
  g_humanoid = testing::LoadHumanoid(RIGSOLVE_GLTF_SAMPLES, RIGSOLVE_IK_DATA, &why);
  if (g_humanoid) {
    Suite s{"CesiumMan humanoid (+ head aim)", g_humanoid->rig.get(), {}, {}};
    Generate(&s, [&](const Pose& g, ProtocolTargets k) { return testing::HumanoidTargets(*g_humanoid, g, k == ProtocolTargets::kPosition); },
             seed++);
    g_suites.push_back(std::move(s));
  } else {
    std::fprintf(stderr, "ik_bench: humanoid skipped: %s\n", why.c_str());
  }
}

Pose MidRangePose(const IkRig& rig) {
  Pose pose = RestPose(rig.skeleton());
  const std::vector<double> x = rig.MidRangeParams();
  rig.ParamsToPose<double>(x.data(), &pose);
  return pose;
}

double Percentile(std::vector<double> t, double p) {
  std::sort(t.begin(), t.end());
  return t.empty() ? 0 : t[std::min(t.size() - 1, static_cast<size_t>(p * (t.size() - 1) + 0.5))];
}

// Solves every problem of a suite with `solve(targets, pose, report)` from mid-range.
template <typename Solve>
Row RunRows(benchmark::State& state, const Suite& s, bool pose_targets, const std::string& solver, Solve solve) {
  const auto& problems = pose_targets ? s.pose : s.position;
  const Pose start = MidRangePose(*s.rig);
  Row row{s.name, pose_targets ? "pose" : "position", solver};
  std::vector<double> times;
  double iterations = 0;
  for (auto _ : state) {
    times.clear();
    row.successes = 0;
    iterations = 0;
    IkReport report;
    for (const std::vector<IkTarget>& t : problems) {
      Pose pose = start;
      solve(t, &pose, &report);
      times.push_back(report.time_us);
      iterations += report.iterations;
      row.successes += report.status != IkStatus::kInvalidInput && testing::ProtocolSuccess(*s.rig, pose, t);
    }
  }
  row.problems = static_cast<int>(problems.size());
  row.median = Percentile(times, 0.5);
  row.p95 = Percentile(times, 0.95);
  row.max = Percentile(times, 1.0);
  row.mean_iterations = iterations / std::max(1, row.problems);
  state.counters["success_%"] = 100.0 * row.successes / std::max(1, row.problems);
  state.counters["median_us"] = row.median;
  state.counters["p95_us"] = row.p95;
  state.counters["max_us"] = row.max;
  state.counters["mean_iters"] = row.mean_iterations;
  g_rows.push_back(row);
  return row;
}

// The rows every other row is compared with: IkSolver on its default backend under the 5 ms clock.
const std::string kBuiltinRow = std::string(IkBackendName(IkBackend::kBuiltin)) + " (rigsolve LM)";

// IkSolver on `backend` under the 5 ms clock, or (iterations > 0) under a deterministic iteration
// budget instead (independent of machine load).
void BenchIkSolver(benchmark::State& state, const Suite* s, bool pose_targets, IkBackend backend, int iterations) {
  IkSolverOptions o;
  o.backend = backend;
  o.start = IkStart::kMidRange;
  o.max_time_us = iterations > 0 ? 0 : kBudgetUs;
  o.max_iterations = iterations > 0 ? iterations : 1000000;  // else the clock binds
  o.max_restarts = 1000000;
  const auto& layout = pose_targets ? s->pose[0] : s->position[0];
  Result<IkSolver> solver = IkSolver::Create(*s->rig, layout, o);
  if (!solver.ok()) {
    state.SkipWithError(solver.status().message().c_str());
    return;
  }
  std::string label = backend == IkBackend::kBuiltin ? kBuiltinRow : std::string(IkBackendName(backend)) + " (ceres::Problem)";
  if (iterations > 0) label += ", " + std::to_string(iterations) + " iterations";
  RunRows(state, *s, pose_targets, label, [&](const std::vector<IkTarget>& t, Pose* pose, IkReport* r) { solver->Solve(t, pose, r); });
}

void BenchCcd(benchmark::State& state, const Suite* s, bool pose_targets) {
  CcdOptions o;
  o.max_time_us = kBudgetUs;
  o.max_iterations = 1000000;
  CcdSolver solver(*s->rig, o);
  RunRows(state, *s, pose_targets, "ccd", [&](const std::vector<IkTarget>& t, Pose* pose, IkReport* r) { solver.Solve(t, pose, r); });
}

void BenchFabrik(benchmark::State& state, const Suite* s, bool pose_targets) {
  FabrikOptions o;
  o.max_time_us = kBudgetUs;
  o.max_iterations = 1000000;
  FabrikSolver solver(*s->rig, o);
  RunRows(state, *s, pose_targets, "fabrik", [&](const std::vector<IkTarget>& t, Pose* pose, IkReport* r) { solver.Solve(t, pose, r); });
}

#ifdef RIGSOLVE_HAVE_KDL
KDL::Frame ToKdl(const Transform<double>& t) {
  const Eigen::Quaterniond& q = t.rotation;
  return KDL::Frame(KDL::Rotation::Quaternion(q.x(), q.y(), q.z(), q.w()), KDL::Vector(t.translation.x(), t.translation.y(), t.translation.z()));
}

// The rig's serial chain from the root to effector 0 as a KDL::Chain whose joints are the rig's
// parameters in order (hinges and Euler axes; locked joints fixed). False for anything else (ball and
// swing-twist joints, a translating root, a branch).
bool ToKdlChain(const IkRig& rig, KDL::Chain* chain) {
  const Skeleton& s = rig.skeleton();
  if (rig.translation_offset() >= 0) return false;
  std::vector<int> path;
  for (int j = rig.effector(0).joint; j != kNoParent; j = s.parent(j)) path.insert(path.begin(), j);
  KDL::Joint joint(KDL::Joint::None);
  KDL::Frame tip = KDL::Frame::Identity();
  int params = 0;
  auto rotary = [&](const Eigen::Vector3d& axis) {
    chain->addSegment(KDL::Segment(joint, tip));
    const Eigen::Vector3d a = axis.normalized();
    joint = KDL::Joint(KDL::Vector::Zero(), KDL::Vector(a.x(), a.y(), a.z()), KDL::Joint::RotAxis);
    tip = KDL::Frame::Identity();
    ++params;
  };
  for (int j : path) {
    if (s.rest_local(j).scale != Eigen::Vector3d::Ones()) return false;
    tip = tip * ToKdl(s.rest_local(j));
    const JointModel& m = rig.joint(j);
    if (rig.param_offset(j) >= 0 && rig.param_offset(j) != params) return false;  // parameters off the path
    switch (m.type) {
      case JointType::kLocked: break;
      case JointType::kHinge: rotary(m.axis); break;
      case JointType::kEuler:
        for (char c : m.euler_order) rotary(Eigen::Vector3d::Unit(c == 'X' ? 0 : c == 'Y' ? 1 : 2));
        break;
      default: return false;
    }
  }
  const Eigen::Vector3d& o = rig.effector(0).offset;
  chain->addSegment(KDL::Segment(joint, tip * KDL::Frame(KDL::Vector(o.x(), o.y(), o.z()))));
  return params == rig.num_params() && static_cast<int>(chain->getNrOfJoints()) == params;
}

KDL::Frame TargetFrame(const IkTarget& t) {
  const Eigen::Quaterniond q = t.type == IkTargetType::kPose ? t.orientation.normalized() : Eigen::Quaterniond::Identity();
  return KDL::Frame(KDL::Rotation::Quaternion(q.x(), q.y(), q.z(), q.w()), KDL::Vector(t.position.x(), t.position.y(), t.position.z()));
}

// kind: 0 = LMA, 1 = NR_JL.
void BenchKdl(benchmark::State& state, const Suite* s, bool pose_targets, int kind) {
  const IkRig& rig = *s->rig;
  KDL::Chain chain;
  if (!ToKdlChain(rig, &chain)) {
    state.SkipWithError("chain not convertible to KDL");
    return;
  }
  const unsigned n = chain.getNrOfJoints();
  KDL::JntArray q_min(n), q_max(n), q_init(n), q_out(n);
  const std::vector<double> mid = rig.MidRangeParams();
  for (unsigned i = 0; i < n; ++i) {
    q_min(i) = rig.lower_bounds()[i];
    q_max(i) = rig.upper_bounds()[i];
    q_init(i) = mid[i];
  }
  {  // The conversion, checked: KDL's forward kinematics at the mid-range start equals ours.
    KDL::ChainFkSolverPos_recursive check(chain);
    KDL::Frame f;
    check.JntToCart(q_init, f);
    Eigen::Vector3d p;
    Eigen::Quaterniond q;
    testing::EffectorFrame(rig, MidRangePose(rig), 0, &p, &q);
    double x, y, z, w;
    f.M.GetQuaternion(x, y, z, w);
    const double dp = (Eigen::Vector3d(f.p.x(), f.p.y(), f.p.z()) - p).norm();
    const double dq = q.angularDistance(Eigen::Quaterniond(w, x, y, z));
    if (dp > 1e-9 || dq > 1e-9) {
      state.SkipWithError("KDL chain conversion disagrees with rigsolve's forward kinematics");
      return;
    }
  }
  Eigen::Matrix<double, 6, 1> weights;
  weights << 1, 1, 1, pose_targets ? 1 : 0, pose_targets ? 1 : 0, pose_targets ? 1 : 0;
  KDL::ChainIkSolverPos_LMA lma(chain, weights, 1e-6, 500);
  KDL::ChainFkSolverPos_recursive fk(chain);
  KDL::ChainIkSolverVel_pinv vel(chain);
  KDL::ChainIkSolverPos_NR_JL nr_jl(chain, q_min, q_max, fk, vel, 1000, 1e-6);
  std::vector<double> x(n);
  const std::string name = kind == 0 ? "kdl ChainIkSolverPos_LMA (one attempt)" : "kdl ChainIkSolverPos_NR_JL (one attempt)";
  RunRows(state, *s, pose_targets, name, [&](const std::vector<IkTarget>& t, Pose* pose, IkReport* r) {
    const KDL::Frame goal = TargetFrame(t[0]);
    const auto t0 = std::chrono::steady_clock::now();
    const int rc = kind == 0 ? lma.CartToJnt(q_init, goal, q_out) : nr_jl.CartToJnt(q_init, goal, q_out);
    r->time_us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
    r->iterations = kind == 0 ? lma.lastNrOfIter : 0;  // NR_JL does not report its iterations
    r->status = rc >= 0 ? IkStatus::kConverged : IkStatus::kUnreachableBestEffort;
    for (unsigned i = 0; i < n; ++i) x[i] = q_out(i);
    rig.ParamsToPose<double>(x.data(), pose);
  });
}
#endif

// The per-frame use: the humanoid's targets move along a smooth path (joint-space interpolation
// between random configurations, <= 1 cm per frame for every effector), solved warm-started from the
// previous frame's answer.
void BenchHumanoidWarm(benchmark::State& state) {
  const IkRig& rig = *g_humanoid->rig;
  std::mt19937 rng(77);
  std::vector<std::vector<IkTarget>> frames;
  std::vector<double> a = testing::RandomParamsWithinLimits(rig, rng), b = testing::RandomParamsWithinLimits(rig, rng);
  const Pose first = testing::PoseOf(rig, a);
  std::vector<IkTarget> last = testing::HumanoidTargets(*g_humanoid, first);
  while (static_cast<int>(frames.size()) < NumProblems()) {
    for (int step = 1; step <= 4000 && static_cast<int>(frames.size()) < NumProblems(); ++step) {
      const double u = static_cast<double>(step) / 4000;
      std::vector<double> x(a.size());
      for (size_t i = 0; i < x.size(); ++i) x[i] = a[i] + u * (b[i] - a[i]);
      std::vector<IkTarget> t = testing::HumanoidTargets(*g_humanoid, testing::PoseOf(rig, x));
      double move = 0;
      for (size_t k = 0; k < t.size(); ++k) move = std::max(move, (t[k].position - last[k].position).norm());
      if (move < 0.005) continue;
      frames.push_back(t);
      last = t;
    }
    a = b;
    b = testing::RandomParamsWithinLimits(rig, rng);
  }
  IkSolverOptions o;  // start kPose: the previous frame
  o.max_time_us = kBudgetUs;
  o.max_iterations = 1000000;
  o.previous_weight = std::getenv("RIGSOLVE_IK_BENCH_PREVIOUS_WEIGHT") ? std::atof(std::getenv("RIGSOLVE_IK_BENCH_PREVIOUS_WEIGHT")) : 0.0;
  Result<IkSolver> solver = IkSolver::Create(rig, frames[0], o);
  std::vector<double> times;
  int converged = 0;
  double iterations = 0;
  for (auto _ : state) {
    times.clear();
    converged = 0;
    iterations = 0;
    Pose pose = first;
    IkReport report;
    for (const auto& t : frames) {
      solver->Solve(t, &pose, &report);
      times.push_back(report.time_us);
      iterations += report.iterations;
      converged += report.status == IkStatus::kConverged;
    }
  }
  state.counters["converged_%"] = 100.0 * converged / frames.size();
  state.counters["median_us"] = Percentile(times, 0.5);
  state.counters["p95_us"] = Percentile(times, 0.95);
  state.counters["max_us"] = Percentile(times, 1.0);
  state.counters["mean_iters"] = iterations / frames.size();
  char line[512];
  std::snprintf(line, sizeof line,
                "| CesiumMan humanoid, warm-started along a smooth path | pose + aim | %s | %d / %zu converged | %.1f | "
                "%.1f | %.1f | %.1f |",
                kBuiltinRow.c_str(), converged, frames.size(), Percentile(times, 0.5), Percentile(times, 0.95), Percentile(times, 1.0),
                iterations / frames.size());
  g_warm = line;
}

// Google Benchmark's own timing of one cold solve (mid-range start), cycling through the problems.
void BenchSingleSolve(benchmark::State& state, const Suite* s, bool pose_targets) {
  const auto& problems = pose_targets ? s->pose : s->position;
  IkSolverOptions o;
  o.start = IkStart::kMidRange;
  o.max_time_us = kBudgetUs;
  o.max_iterations = 1000000;
  o.max_restarts = 1000000;
  Result<IkSolver> solver = IkSolver::Create(*s->rig, problems[0], o);
  const Pose start = MidRangePose(*s->rig);
  Pose pose = start;
  IkReport report;
  size_t i = 0;
  for (auto _ : state) {
    pose = start;
    solver->Solve(problems[i], &pose, &report);
    benchmark::DoNotOptimize(pose.local.data());
    i = (i + 1) % problems.size();
  }
}

void PrintMarkdown() {
  std::map<std::string, double> builtin_median;
  for (const Row& r : g_rows) {
    if (r.solver == kBuiltinRow) builtin_median[r.chain + r.targets] = r.median;
  }
  std::printf("\n| chain | targets | solver | success (5 ms unless stated) | median µs | p95 µs | max µs | mean iterations | median / builtin |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|\n");
  for (const Row& r : g_rows) {
    const double base = builtin_median[r.chain + r.targets];
    char iterations[32];
    std::snprintf(iterations, sizeof iterations, "%.1f", r.mean_iterations);
    std::printf("| %s | %s | %s | %.1f %% (%d / %d) | %.1f | %.1f | %.1f | %s | %s |\n", r.chain.c_str(), r.targets.c_str(),
                r.solver.c_str(), 100.0 * r.successes / std::max(1, r.problems), r.successes, r.problems, r.median, r.p95, r.max,
                r.solver.find("NR_JL") != std::string::npos ? "-" : iterations, r.solver == kBuiltinRow ? "1" : (base > 0 ? std::to_string(r.median / base).substr(0, 5).c_str() : "-"));
  }
  if (!g_warm.empty()) std::printf("%s\n", g_warm.c_str());
#ifndef RIGSOLVE_HAVE_KDL
  std::printf("\nKDL (ChainIkSolverPos_LMA, ChainIkSolverPos_NR_JL): orocos_kdl not found at configure time, not compared.\n");
#endif
}

void Register() {
  for (const Suite& s : g_suites) {
    const bool has_aim = s.rig == (g_humanoid ? g_humanoid->rig.get() : nullptr);  // CCD and FABRIK take no aim target
    for (bool pose : {true, false}) {
      const std::string tag = s.name + (pose ? "/pose" : "/position");
      benchmark::RegisterBenchmark(("protocol/builtin/" + tag).c_str(), BenchIkSolver, &s, pose, IkBackend::kBuiltin, 0)
          ->Iterations(1)
          ->Unit(benchmark::kMillisecond);
      benchmark::RegisterBenchmark(("protocol/builtin-400-iterations/" + tag).c_str(), BenchIkSolver, &s, pose, IkBackend::kBuiltin, 400)
          ->Iterations(1)
          ->Unit(benchmark::kMillisecond);
      benchmark::RegisterBenchmark(("protocol/ceres/" + tag).c_str(), BenchIkSolver, &s, pose, IkBackend::kCeres, 0)
          ->Iterations(1)
          ->Unit(benchmark::kMillisecond);
      if (has_aim) continue;
      benchmark::RegisterBenchmark(("protocol/ccd/" + tag).c_str(), BenchCcd, &s, pose)->Iterations(1)->Unit(benchmark::kMillisecond);
      if (!pose) {  // FABRIK solves position targets only
        benchmark::RegisterBenchmark(("protocol/fabrik/" + tag).c_str(), BenchFabrik, &s, pose)->Iterations(1)->Unit(benchmark::kMillisecond);
      }
#ifdef RIGSOLVE_HAVE_KDL
      benchmark::RegisterBenchmark(("protocol/kdl-lma/" + tag).c_str(), BenchKdl, &s, pose, 0)->Iterations(1)->Unit(benchmark::kMillisecond);
      if (pose) {  // NR_JL's pseudo-inverse solves the full twist: pose targets only
        benchmark::RegisterBenchmark(("protocol/kdl-nr-jl/" + tag).c_str(), BenchKdl, &s, pose, 1)->Iterations(1)->Unit(benchmark::kMillisecond);
      }
#endif
    }
  }
  if (g_humanoid) benchmark::RegisterBenchmark("warm/humanoid", BenchHumanoidWarm)->Iterations(1)->Unit(benchmark::kMillisecond);
  for (const Suite& s : g_suites) {
    for (bool pose : {true, false}) {
      benchmark::RegisterBenchmark(("solve/" + s.name + (pose ? "/pose" : "/position")).c_str(), BenchSingleSolve, &s, pose)
          ->Unit(benchmark::kMicrosecond);
    }
  }
}

}  // namespace
}  // namespace rigsolve

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  rigsolve::BuildSuites();
  rigsolve::Register();
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  rigsolve::PrintMarkdown();
  return 0;
}
