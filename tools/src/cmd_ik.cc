// rigsolve ik MODEL.glb --rig RIG.json --problems P.csv -o S.csv [--start rest|mid-range|previous]
//     [--restarts N] [--budget-us N] [--max-iterations N] [--seed N] [--solver lm|ccd|fabrik]
//     [--backend builtin|ceres] [--previous-weight W] [--max-joint-step RAD] [--null-space-avoidance GAIN]
//
// --solver lm (the default) is IkSolver, whose --backend is builtin (rigsolve's projected
// Levenberg-Marquardt, IkBackend::kBuiltin, the default) or ceres (Ceres itself, IkBackend::kCeres);
// ccd and fabrik are the baselines of ccd.h / fabrik.h, for which --restarts and --backend ceres are
// ignored with a warning. The last three are IkSolverOptions' frame-to-frame tracking options
// (docs/ik-rig.md): they act on warm starts only, so they need --start previous (each problem starts
// from the previous answer) and --solver lm. The summary line on stdout names the solver (and with lm
// the backend) that ran.
//
// P.csv (header row `id,effector,px,py,pz,qx,qy,qz,qw,weight`): rows sharing an id are one problem with
// several effectors (named as in the rig file); an empty quaternion means a position target, a full
// one a pose target; an empty weight means 1. Model space. Problems are solved in order of first
// appearance. S.csv: one row per problem, `id,status,iterations,time_us,max_position_error,
// max_orientation_error`, then for every skeleton joint in order its local rotation qx,qy,qz,qw and
// local translation tx,ty,tz (columns named JOINT.qx ...), so that anyone can check the answer by
// forward kinematics. time_us is the solve alone (no file I/O, no setup).
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <sstream>

#include "cli_util.h"
#include "commands.h"
#include "rigsolve/ik/ik_evaluate.h"
#include "rigsolve/ik/ik_rig_json.h"
#include "rigsolve/ik/ik_solver.h"
#include "rigsolve/io/gltf.h"

#if __has_include("rigsolve/ik/ccd.h")
#include "rigsolve/ik/ccd.h"
#define RIGSOLVE_HAVE_CCD 1
#endif
#if __has_include("rigsolve/ik/fabrik.h")
#include "rigsolve/ik/fabrik.h"
#define RIGSOLVE_HAVE_FABRIK 1
#endif

namespace rigsolve::cli {
namespace {

std::string QuoteCsv(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}


struct Problem {
  std::string id;
  std::vector<IkTarget> targets;
};

Result<std::vector<Problem>> ReadProblems(const std::string& path, const IkRig& rig) {
  const std::vector<std::string> header = {"id", "effector", "px", "py", "pz", "qx", "qy", "qz", "qw", "weight"};
  Result<std::vector<CsvRow>> rows = ReadCsv(path, header);
  if (!rows.ok()) return rows.status();
  std::vector<Problem> problems;
  std::map<std::string, size_t> index;
  for (const CsvRow& row : *rows) {
    const std::string where = path + ":" + std::to_string(row.line);
    const std::vector<std::string>& f = row.fields;
    if (f[0].empty()) return InvalidArgument(where + ": empty id");
    const int e = rig.FindEffector(f[1]);
    if (e < 0) return InvalidArgument(where + ": effector '" + f[1] + "' is not in the rig");
    Eigen::Vector3d p;
    for (int k = 0; k < 3; ++k) {
      Result<double> v = ParseNumber(f[2 + k], where + " (" + header[2 + k] + ")");
      if (!v.ok()) return v.status();
      p[k] = *v;
    }
    int given = 0;
    for (int k = 5; k < 9; ++k) given += !f[k].empty();
    if (given != 0 && given != 4) return InvalidArgument(where + ": give all of qx,qy,qz,qw (a pose target) or none (a position target)");
    double weight = 1;
    if (!f[9].empty()) {
      Result<double> w = ParseNumber(f[9], where + " (weight)");
      if (!w.ok()) return w.status();
      if (*w < 0) return InvalidArgument(where + ": weight must be >= 0");
      weight = *w;
    }
    IkTarget t = IkTarget::Position(e, p, weight);
    if (given == 4) {
      double q[4];
      for (int k = 0; k < 4; ++k) {
        Result<double> v = ParseNumber(f[5 + k], where + " (" + header[5 + k] + ")");
        if (!v.ok()) return v.status();
        q[k] = *v;
      }
      const Eigen::Quaterniond quat(q[3], q[0], q[1], q[2]);
      if (quat.norm() < 1e-9) return InvalidArgument(where + ": the quaternion is zero");
      t = IkTarget::Pose(e, p, quat.normalized(), weight);
    }
    auto [it, inserted] = index.emplace(f[0], problems.size());
    if (inserted) problems.push_back({f[0], {}});
    problems[it->second].targets.push_back(t);
  }
  if (problems.empty()) return InvalidArgument(path + ": no problems (only a header)");
  return problems;
}

// A key for a target layout: the solver is built once per layout.
std::string LayoutKey(const std::vector<IkTarget>& targets) {
  std::string key;
  for (const IkTarget& t : targets) key += std::to_string(static_cast<int>(t.type)) + ":" + std::to_string(t.effector) + ";";
  return key;
}

}  // namespace

int RunIk(const IkOptions& options) {
  const bool ccd = options.solver == "ccd", fabrik = options.solver == "fabrik";
#ifndef RIGSOLVE_HAVE_CCD
  if (ccd) return Fail("--solver ccd is not available in this build (no rigsolve/ik/ccd.h)");
#endif
#ifndef RIGSOLVE_HAVE_FABRIK
  if (fabrik) return Fail("--solver fabrik is not available in this build (no rigsolve/ik/fabrik.h)");
#endif
  const bool tracking = options.previous_weight > 0 || options.max_joint_step > 0 || options.null_space_avoidance > 0;
  if (tracking && (options.start != "previous" || ccd || fabrik)) {
    return Fail("--previous-weight, --max-joint-step and --null-space-avoidance act on warm starts: they need "
                "--start previous and --solver lm");
  }
  // The next two are also IkSolverOptions::Validate rules (checked below); kept here to word them by flag.
  const bool on_ceres = options.backend == "ceres";
  if (options.max_joint_step > 0 && on_ceres) {
    return Fail("--max-joint-step applies to the built-in solver only (--backend builtin), not to --backend ceres");
  }
  if (options.null_space_avoidance > 0 && options.previous_weight <= 0) {
    return Fail("--null-space-avoidance needs --previous-weight > 0 (it moves the start along the null space of "
                "the pull towards the previous answer)");
  }
  if ((ccd || fabrik) && (options.restarts > 0 || on_ceres)) {
    Warn("--restarts and --backend ceres apply to --solver lm only; ignored");
  }
  if (Status s = CheckOutputPath(options.output, {".csv"}, {options.file, options.rig, options.problems}); !s.ok()) {
    return Fail(s.message());
  }
  Result<GltfDocument> doc = ReadGltf(options.file);
  if (!doc.ok()) return Fail(doc.status().message());
  if (doc->skins.empty()) return Fail(options.file + ": has no skin, so no skeleton to solve for");
  const Skeleton& skeleton = doc->skins[0].skeleton;
  Result<IkRig> rig = ReadIkRig(skeleton, options.rig);
  if (!rig.ok()) return Fail(rig.status().message());
  Result<std::vector<Problem>> problems = ReadProblems(options.problems, *rig);
  if (!problems.ok()) return Fail(problems.status().message());
  for (const Problem& p : *problems) {
    Status s = ValidateTargets(*rig, p.targets);
    if (!s.ok()) return Fail(options.problems + ": problem '" + p.id + "': " + s.message());
  }

  IkSolverOptions so;
  so.backend = on_ceres ? IkBackend::kCeres : IkBackend::kBuiltin;
  so.start = options.start == "rest" ? IkStart::kRest : options.start == "mid-range" ? IkStart::kMidRange : IkStart::kPose;
  so.max_restarts = options.restarts;
  so.max_time_us = options.budget_us;
  so.max_iterations = options.max_iterations;
  so.seed = options.seed;
  so.previous_weight = options.previous_weight;
  so.max_joint_step = options.max_joint_step;
  so.null_space_avoidance = options.null_space_avoidance;
  if (Status s = so.Validate(); !s.ok()) return Fail(s.message());
  std::map<std::string, std::unique_ptr<IkSolver>> solvers;
#ifdef RIGSOLVE_HAVE_CCD
  CcdOptions ccd_options;
  ccd_options.max_time_us = options.budget_us;
  ccd_options.max_iterations = options.max_iterations;
  if (ccd) {
    if (Status s = ccd_options.Validate(); !s.ok()) return Fail(s.message());
  }
  std::unique_ptr<CcdSolver> ccd_solver = ccd ? std::make_unique<CcdSolver>(*rig, ccd_options) : nullptr;
#endif
#ifdef RIGSOLVE_HAVE_FABRIK
  FabrikOptions fabrik_options;
  fabrik_options.max_time_us = options.budget_us;
  fabrik_options.max_iterations = options.max_iterations;
  if (fabrik) {
    if (Status s = fabrik_options.Validate(); !s.ok()) return Fail(s.message());
  }
  std::unique_ptr<FabrikSolver> fabrik_solver = fabrik ? std::make_unique<FabrikSolver>(*rig, fabrik_options) : nullptr;
#endif

  // The start pose of the other solvers (IkSolver starts by its own IkStart).
  const Pose rest = RestPose(skeleton);
  Pose mid = rest;
  {
    const std::vector<double> x = rig->MidRangeParams();
    rig->ParamsToPose<double>(x.data(), &mid);
  }

  std::ostringstream out;
  out << "id,status,iterations,time_us,max_position_error,max_orientation_error";
  for (int j = 0; j < skeleton.num_joints(); ++j) {
    for (const char* c : {"qx", "qy", "qz", "qw", "tx", "ty", "tz"}) out << "," << QuoteCsv(skeleton.name(j) + "." + c);
  }
  out << "\n";
  Pose pose = rest;
  IkReport report;
  std::map<IkStatus, int> counts;
  for (const Problem& p : *problems) {
    if (options.start != "previous") pose = options.start == "mid-range" && (ccd || fabrik) ? mid : rest;
    if (ccd || fabrik) {
#ifdef RIGSOLVE_HAVE_CCD
      if (ccd) ccd_solver->Solve(p.targets, &pose, &report);
#endif
#ifdef RIGSOLVE_HAVE_FABRIK
      if (fabrik) fabrik_solver->Solve(p.targets, &pose, &report);
#endif
    } else {
      std::unique_ptr<IkSolver>& solver = solvers[LayoutKey(p.targets)];
      if (!solver) {
        Result<IkSolver> created = IkSolver::Create(*rig, p.targets, so);
        if (!created.ok()) return Fail(options.problems + ": problem '" + p.id + "': " + created.status().message());
        solver = std::make_unique<IkSolver>(std::move(created).value());
      }
      solver->Solve(p.targets, &pose, &report);
    }
    ++counts[report.status];
    char numbers[160];
    std::snprintf(numbers, sizeof numbers, ",%s,%d,%.3f,%.9g,%.9g", IkStatusName(report.status), report.iterations, report.time_us,
                  report.max_position_error, report.max_orientation_error);
    out << QuoteCsv(p.id) << numbers;
    for (int j = 0; j < skeleton.num_joints(); ++j) {
      const Transform<double>& t = pose.local[j];
      char joint[7 * 26];
      std::snprintf(joint, sizeof joint, ",%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g", t.rotation.x(), t.rotation.y(), t.rotation.z(),
                    t.rotation.w(), t.translation.x(), t.translation.y(), t.translation.z());
      out << joint;
    }
    out << "\n";
  }
  Status written = WriteFileAtomically(options.output, {options.file, options.rig, options.problems}, [&](const std::string& temp) {
    std::ofstream f(temp, std::ios::binary);
    f << out.str();
    f.close();
    return f ? Status::Ok() : IoError(temp + ": write failed");
  });
  if (!written.ok()) return Fail(written.message());
  const std::string ran = ccd || fabrik ? options.solver : "lm, backend " + std::string(IkBackendName(so.backend));
  std::cout << problems->size() << " problems (solver " << ran << "): " << counts[IkStatus::kConverged] << " converged, "
            << counts[IkStatus::kUnreachableBestEffort] << " unreachable_best_effort, " << counts[IkStatus::kBudgetExhausted]
            << " budget_exhausted, " << counts[IkStatus::kInvalidInput] << " invalid_input\n";
  return 0;
}

}  // namespace rigsolve::cli
