// rigsolve decompose --rest REST.obj --frames 'DIR/*.obj' --bones N [--hierarchy] [--method lbs|dqs]
//   [--max-influences 4] [--max-iterations 30] [--fps 30] [--seed 0] [--threads N] -o OUT.glb [--report R.json]
//   [--error-colors]
//
// Bones, weights and per-frame transforms from a mesh sequence alone (fitting/decompose.h); with
// --hierarchy a joint tree inferred from the bones and the poses re-fitted with it. Writes a skinned,
// animated .glb (frame i at time i / fps), so that `rigsolve pose OUT.glb --times 0:(F-1)/fps:1/fps
// [--method dqs]` reproduces the frames. --error-colors adds the per-vertex RMSE as COLOR_0 (ErrorColors).
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "cli_util.h"
#include "commands.h"
#include "fit_report.h"
#include "rigsolve/fitting/decompose.h"
#include "rigsolve/io/gltf_rigged_mesh.h"
#include "rigsolve/io/obj.h"

namespace rigsolve::cli {

int RunDecompose(const DecomposeOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  if (Status s = CheckOutputs(options.output, options.report, {options.rest}); !s.ok()) return Fail(s.message());
  Result<ObjMesh> rest = ReadObj(options.rest);
  if (!rest.ok()) return Fail(rest.status().message());
  const int nv = static_cast<int>(rest->positions.rows());
  if (options.bones > nv) {
    return Fail(options.rest + ": --bones " + std::to_string(options.bones) + " is more than its " + std::to_string(nv) + " vertices");
  }
  Result<MeshSequence> seq = LoadFrames(options.frames, nv);
  if (!seq.ok()) return Fail(seq.status().message());
  std::vector<std::string> inputs = seq->files;
  inputs.push_back(options.rest);
  if (Status s = CheckOutputs(options.output, options.report, inputs); !s.ok()) return Fail(s.message());  // an output among the frames
  const int nf = static_cast<int>(seq->frames.size());
  Result<SkinningMethod> method = ParseSkinningMethod(options.method);
  if (!method.ok()) return Fail(method.status().message());

  rigsolve::DecomposeProblem problem;
  problem.rest = &rest->positions;
  problem.frames = seq->frames;
  problem.triangles = rest->indices;
  rigsolve::DecomposeOptions opt;
  opt.num_bones = options.bones;
  opt.method = *method;
  opt.max_influences = options.max_influences;
  opt.max_iterations = options.max_iterations;
  opt.seed = options.seed;
  opt.hierarchy = options.hierarchy;
  opt.num_threads = options.threads;
  opt.backend = *ParseFitBackend(options.backend);  // CLI11 checked the spelling
  ProgressBar bar("decompose:");
  opt.progress = [&](const DecomposeProgress& p) {
    const int total = p.stage == "init" ? options.bones : p.stage == "alternate" ? options.max_iterations : 3;
    char detail[96];
    std::snprintf(detail, sizeof detail, "%s, rmse %.3g of the diagonal", p.stage.c_str(), p.rmse_relative);
    bar.Update(std::min(p.iteration, total), total, detail);
    return true;
  };
  DecomposeResult result;
  if (Status s = Decompose(problem, opt, &result); !s.ok()) return Fail(options.rest + ": " + s.message());
  const DecomposeReport& report = result.report;
  const double diagonal = report.bbox_diagonal > 0 ? report.bbox_diagonal : 1.0;
  for (const DecomposeIteration& it : report.iterations) {
    if (it.stage != "init") std::printf("%s %d: rmse %.3g (%.3g of the diagonal), %.2f s\n", it.stage.c_str(), it.iteration, it.rmse, it.rmse / diagonal, it.seconds);
  }
  std::printf("decompose: %d vertices, %d frames, %d bones (%d with weight), rmse %.3g of the diagonal", nv, nf,
              options.bones, report.num_bones_used, report.rmse / diagonal);
  if (options.hierarchy) {
    std::printf(" (free bones %.3g; their joints drifted by up to %.3g of the diagonal)", report.rmse_free / diagonal,
                report.max_joint_drift / diagonal);
  }
  std::printf(", %.2f s\n", report.time_total);

  std::vector<double> times(nf);
  for (int f = 0; f < nf; ++f) times[f] = f / options.fps;
  MeshPrimitive prim;
  prim.positions = rest->positions;
  prim.indices = rest->indices;
  prim.weights = result.weights;
  if (options.error_colors) prim.colors = ErrorColors(report.vertex_rmse);
  Result<GltfDocument> out = RiggedMeshDocument(result.skeleton, std::move(prim), times, result.poses, "decomposition");
  if (!out.ok()) return Fail(options.rest + ": " + out.status().message());
  const GltfWriteOptions write = AllInfluencesWriteOptions(*out);
  if (Status s = WriteFileAtomically(options.output, inputs, [&](const std::string& temp) { return WriteGlb(temp, *out, write); }); !s.ok()) {
    return Fail(s.message());
  }
  if (options.method == "dqs") std::printf("decompose: fitted for DQS; play back with `rigsolve pose --method dqs`\n");
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (!options.report.empty()) {
    nlohmann::json iterations = nlohmann::json::array();
    for (const DecomposeIteration& it : report.iterations) {
      iterations.push_back({{"stage", it.stage}, {"iteration", it.iteration}, {"rmse", it.rmse},
                            {"rmse_relative", it.rmse / diagonal}, {"seconds", it.seconds}});
    }
    nlohmann::json joints = nlohmann::json::array();
    for (int j = 0; j < result.skeleton.num_joints(); ++j) {
      nlohmann::json joint = {{"name", result.skeleton.name(j)}, {"parent", result.skeleton.parent(j)}};
      const Eigen::Vector3d p = result.bone_rest[j].translation();
      joint["position"] = {p.x(), p.y(), p.z()};
      if (options.hierarchy) joint["drift_before"] = report.joint_drift[j];
      joints.push_back(joint);
    }
    nlohmann::json json = {{"rest", options.rest}, {"frames", seq->files.size()}, {"vertices", nv},
                           {"bones", options.bones}, {"bones_used", report.num_bones_used},
                           {"bones_reseeded", report.num_reseeded}, {"hierarchy", options.hierarchy},
                           {"method", options.method}, {"backend", options.backend},
                           {"max_influences", options.max_influences},
                           {"seed", options.seed}, {"fps", options.fps}, {"diagonal", report.bbox_diagonal},
                           {"rmse_init", report.rmse_init}, {"rmse_free", report.rmse_free}, {"rmse", report.rmse},
                           {"rmse_relative", report.rmse / diagonal}, {"max_error", report.max_error},
                           {"iterations", iterations}, {"joints", joints},
                           {"timings", {{"init_seconds", report.time_init}, {"alternate_seconds", report.time_alternate},
                                        {"hierarchy_seconds", report.time_hierarchy}, {"decompose_seconds", report.time_total},
                                        {"total_seconds", seconds}}},
                           {"vertex_rmse", report.vertex_rmse}};
    if (options.hierarchy) {
      json["rmse_hierarchy"] = report.rmse_hierarchy;
      json["hierarchy_rmse_cost"] = report.rmse_hierarchy - report.rmse_free;
      json["max_joint_drift_before"] = report.max_joint_drift;
      json["max_joint_drift_after"] = 0.0;
    }
    if (Status s = WriteJsonReport(options.report, inputs, json); !s.ok()) return Fail(s.message());
  }
  return 0;
}

}  // namespace rigsolve::cli
