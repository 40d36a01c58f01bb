// rigsolve fit-weights MODEL.glb --frames 'DIR/*.obj' [--animation N|NAME] [--method lbs|dqs] [--fps 30]
//   [--max-influences 4] [--smooth 1e-4] [--backend builtin|ceres] [--threads N] -o OUT.glb [--report R.json]
//   [--error-colors]
//
// Skinning weights (fitting/weight_fit.h) from the model's skeleton, its animation sampled at i / fps
// for OBJ frame i, and the observed frames (in the vertex order `rigsolve pose -o OUT.obj` writes, see
// io/mesh_sequence.h). Writes the model with the fitted weights (k > 4 as two JOINTS/WEIGHTS sets) and its
// animation, so that `rigsolve pose OUT.glb --times 0:(F-1)/fps:1/fps` reproduces the frames. The file's
// own weights are the fit's start; the fitted ones are compared with them (CompareWeights, and the RMSE
// each gives on the frames). --error-colors adds the per-vertex RMSE as COLOR_0 (ErrorColors). --backend
// ceres solves each vertex as a ceres::Problem (WeightFitOptions::backend); the summary names the backend
// and, on Ceres, its termination counts.
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "cli_util.h"
#include "commands.h"
#include "fit_report.h"
#include "posing.h"
#include "rigsolve/fitting/weight_fit.h"
#include "rigsolve/io/gltf_rigged_mesh.h"
#include "rigsolve/rig/fk.h"
#include "rigsolve/skin/weight_init.h"

namespace rigsolve::cli {

int RunFitWeights(const FitWeightsOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  if (Status s = CheckOutputs(options.output, options.report, {options.file}); !s.ok()) return Fail(s.message());
  Result<FitModel> model = LoadFitModel(options.file);
  if (!model.ok()) return Fail(model.status().message());
  const Skeleton& skeleton = model->skeleton();
  Result<int> animation = FindAnimation(model->doc, options.animation);
  if (!animation.ok()) return Fail(options.file + ": " + animation.status().message());
  if (*animation < 0) return Fail(options.file + ": has no animation to match the frames with");
  const int nv = static_cast<int>(model->mesh.rest.rows());
  Result<MeshSequence> seq = LoadFrames(options.frames, nv);
  if (!seq.ok()) return Fail(seq.status().message());
  std::vector<std::string> inputs = seq->files;
  inputs.push_back(options.file);
  if (Status s = CheckOutputs(options.output, options.report, inputs); !s.ok()) return Fail(s.message());  // an output among the frames
  const int nf = static_cast<int>(seq->frames.size());
  Result<SkinningMethod> method = ParseSkinningMethod(options.method);
  if (!method.ok()) return Fail(method.status().message());

  // Skinning matrices of the animation at i / fps.
  std::vector<std::vector<Affine3<double>>> skinning(nf, std::vector<Affine3<double>>(skeleton.num_joints()));
  std::vector<Affine3<double>> model_space(skeleton.num_joints());
  for (int f = 0; f < nf; ++f) {
    Pose pose = RestPose(skeleton);
    SampleAnimation(model->doc.animations[*animation], skeleton, f / options.fps, &pose);
    LocalToModel<double>(skeleton, pose.local, model_space);
    SkinningMatrices<double>(skeleton, model_space, skinning[f]);
  }

  // The character as the file shows it at rest (default morph weights applied). Weight fitting has one
  // rest shape for every frame: morph weights the animation changes are not followed, and say so.
  const Points3d rest = MorphedRest(model->mesh);
  for (const MorphWeightChannel& c : model->doc.animations[*animation].morph_channels) {
    for (const Mesh& mesh : model->doc.meshes) {
      if (mesh.skin == 0 && mesh.source_node == c.target) {
        Warn(options.file + ": animation '" + model->doc.animations[*animation].name + "' changes the morph weights of mesh '" +
             mesh.name + "'; fit-weights fits the mesh at its default morph weights");
      }
    }
  }
  WeightFitProblem problem;
  problem.rest = &rest;
  problem.skinning = skinning;
  problem.frames = seq->frames;
  if (options.smooth > 0) problem.triangles = model->mesh.indices;
  problem.initial = &model->mesh.weights;  // the file's weights: a start, and report.rmse_before
  // Weights only on the skin's own joints, not on the ancestors the reader adds to the skeleton: the
  // file's skin keeps its joint list.
  const Skin& skin = model->doc.skins[0];
  std::vector<uint8_t> mask;
  if (!skin.joint_of_slot.empty()) {
    Result<std::vector<uint8_t>> m = JointMask(skeleton.num_joints(), skin.joint_of_slot);
    if (!m.ok()) return Fail(options.file + ": skin '" + skin.name + "': " + m.status().message());
    mask = std::move(*m);
    problem.joint_mask = mask;
  }
  WeightFitOptions fit;
  fit.method = *method;
  fit.max_influences = options.max_influences;
  fit.smoothness = options.smooth;
  fit.num_threads = options.threads;
  fit.backend = *ParseFitBackend(options.backend);  // CLI11 checked the spelling
  ProgressBar bar("fit-weights: vertices");
  fit.progress = [&](double done) {
    bar.Update(static_cast<int>(done * 1000), 1000);
    return true;
  };
  SkinWeights weights;
  WeightFitReport report;
  if (Status s = FitWeights(problem, fit, &weights, &report); !s.ok()) return Fail(options.file + ": " + s.message());
  bar.Update(1000, 1000, "done");
  const double diagonal = report.bbox_diagonal > 0 ? report.bbox_diagonal : 1.0;
  std::printf("fit-weights: %d vertices, %d frames, %s, backend %s, rmse %.3g -> %.3g (%.3g of the diagonal), max %.3g, "
              "%s, %.2f s\n",
              nv, nf, options.method.c_str(), FitBackendName(report.backend), report.rmse_before, report.rmse_after,
              report.rmse_after / diagonal, report.max_error, WeightFitTerminationName(report.termination),
              report.time_seconds);
  if (report.backend == FitBackend::kCeres) {
    std::printf("fit-weights: ceres: %d solves converged, %d no convergence, %d failed; %s\n", report.ceres_converged,
                report.ceres_no_convergence, report.ceres_failed, report.ceres_report.c_str());
  }
  const WeightComparison compare = CompareWeights(weights, model->mesh.weights, skeleton.num_joints());
  std::printf("fit-weights: against the file's weights: |dw| mean %.3g, max %.3g (dense %d x %d), row L1 mean %.3g, "
              "same dominant joint at %.1f%% of vertices; rmse file %.3g, fitted %.3g\n",
              compare.mean_abs_difference, compare.max_abs_difference, nv, skeleton.num_joints(), compare.mean_row_l1,
              100 * compare.same_dominant_fraction, report.rmse_before, report.rmse_after);

  GltfDocument out = model->doc;
  // Blue exact, red the worst vertex of the whole mesh: one colour per vertex, sliced per part below.
  const Points3d colors = options.error_colors ? ErrorColors(report.vertex_rmse) : Points3d();
  for (const SkinnedMeshSet::Part& part : model->mesh.parts) {
    SkinWeights w = SkinWeights::Zeros(part.num_vertices, weights.influences);
    for (int v = 0; v < part.num_vertices; ++v) {
      for (int i = 0; i < weights.influences; ++i) {
        w.joint(v, i) = weights.joint(part.first_vertex + v, i);
        w.weight(v, i) = weights.weight(part.first_vertex + v, i);
      }
    }
    MeshPrimitive& prim = out.meshes[part.mesh].primitives[part.primitive];
    prim.weights = std::move(w);
    if (options.error_colors) prim.colors = colors.middleRows(part.first_vertex, part.num_vertices);
  }
  const GltfWriteOptions write = AllInfluencesWriteOptions(out);
  std::vector<Diagnostic> losses;
  if (Status s = WriteGlbOutput(options.output, inputs, out, write, &losses); !s.ok()) {
    return Fail(s.message());
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (!options.report.empty()) {
    nlohmann::json iterations = nlohmann::json::array();
    for (size_t i = 0; i < report.sweep_rmse.size(); ++i) {
      iterations.push_back({{"stage", i == 0 ? "first_pass" : "sweep"}, {"iteration", i},
                            {"rmse", report.sweep_rmse[i]}, {"rmse_relative", report.sweep_rmse[i] / diagonal}});
    }
    const nlohmann::json compare_json = {
        {"mean_abs_difference", compare.mean_abs_difference}, {"max_abs_difference", compare.max_abs_difference},
        {"mean_row_l1", compare.mean_row_l1}, {"same_dominant_joint_fraction", compare.same_dominant_fraction},
        {"rmse_file_weights", report.rmse_before}, {"rmse_fitted", report.rmse_after},
        {"rmse_file_weights_relative", report.rmse_before / diagonal}, {"rmse_fitted_relative", report.rmse_after / diagonal}};
    nlohmann::json json = {{"model", options.file}, {"frames", seq->files.size()}, {"vertices", nv},
                           {"method", options.method}, {"backend", FitBackendName(report.backend)},
                           {"max_influences", options.max_influences},
                           {"smooth", options.smooth}, {"fps", options.fps}, {"diagonal", report.bbox_diagonal},
                           {"rmse_before", report.rmse_before}, {"rmse", report.rmse_after},
                           {"rmse_relative", report.rmse_after / diagonal}, {"max_error", report.max_error},
                           {"termination", WeightFitTerminationName(report.termination)}, {"sweeps", report.sweeps},
                           {"solver_iterations", report.iterations}, {"degenerate_vertices", report.num_degenerate},
                           {"pruned_vertices", report.num_pruned}, {"iterations", iterations},
                           {"compare_file_weights", compare_json},
                           {"timings", {{"fit_seconds", report.time_seconds}, {"total_seconds", seconds}}},
                           {"vertex_rmse", report.vertex_rmse}};
    if (report.backend == FitBackend::kCeres) {
      json["ceres"] = {{"converged", report.ceres_converged}, {"no_convergence", report.ceres_no_convergence},
                       {"failed", report.ceres_failed}, {"report", report.ceres_report}};
    }
    json["output_losses"] = LossesJson(losses);
    if (Status s = WriteJsonReport(options.report, inputs, json); !s.ok()) return Fail(s.message());
  }
  return 0;
}

}  // namespace rigsolve::cli
