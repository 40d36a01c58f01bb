// rigsolve fit-pose MODEL.glb --frames 'DIR/*.obj' [--method lbs|dqs] [--fps 30] [--window N]
//   [--smoothness W] [--rest-weight W] [--robust huber:0.01] [--backend builtin|ceres] [--rig RIG.json] [--fit-translations]
//   [--fit-scale] -o OUT.glb [--report R.json]
// rigsolve fit-pose MODEL.glb --markers M.csv --frames O.csv ... (motion-capture markers)
//
// Fits the skeleton's pose in every frame (fitting/pose_fit.h) and writes the model with the fitted
// animation, frame i at time i / fps, so that `rigsolve pose OUT.glb --times 0:(F-1)/fps:1/fps`
// reproduces the frames. Formats (docs/fitting.md):
//   M.csv  header `name,attach,target,x,y,z`: attach `joint` (target a joint name, x y z the offset in its
//          frame, empty = 0), `vertex` (target a vertex index), `surface` (target "v0 v1 v2", x y z the
//          barycentric weights).
//   O.csv  header `frame,name,x,y,z`: the markers' observed model-space positions; frames from 0, a marker
//          without a row (or with empty x y z) in a frame is missing there.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "cli_util.h"
#include "commands.h"
#include "fit_report.h"
#include "rigsolve/fitting/pose_fit.h"
#include "rigsolve/ik/ik_rig_json.h"
#include "rigsolve/io/gltf_rigged_mesh.h"

namespace rigsolve::cli {
namespace {

Result<std::vector<Marker>> ReadMarkers(const std::string& path, const Skeleton& skeleton, int num_vertices) {
  Result<std::vector<CsvRow>> rows = ReadCsv(path, {"name", "attach", "target", "x", "y", "z"});
  if (!rows.ok()) return rows.status();
  std::vector<Marker> markers;
  std::map<std::string, int> seen;
  for (const CsvRow& row : *rows) {
    const std::string where = path + ":" + std::to_string(row.line);
    const std::vector<std::string>& f = row.fields;
    Marker m;
    m.name = f[0];
    if (m.name.empty()) return InvalidArgument(where + ": empty marker name");
    if (!seen.emplace(m.name, 0).second) return InvalidArgument(where + ": marker '" + m.name + "' is defined twice");
    double xyz[3] = {0, 0, 0};
    for (int k = 0; k < 3; ++k) {
      if (f[3 + k].empty()) continue;
      Result<double> v = ParseNumber(f[3 + k], where);
      if (!v.ok()) return v.status();
      xyz[k] = *v;
    }
    auto vertex = [&](const std::string& text) -> Result<int> {
      Result<double> v = ParseNumber(text, where + " (vertex)");
      if (!v.ok()) return v.status();
      if (*v != std::floor(*v) || *v < 0 || *v >= num_vertices) {
        return InvalidArgument(where + ": vertex " + text + " is not in the model's " + std::to_string(num_vertices) + " vertices");
      }
      return static_cast<int>(*v);
    };
    if (f[1] == "joint") {
      m.kind = Marker::kJoint;
      m.joint = skeleton.FindJoint(f[2]);
      if (m.joint < 0) return InvalidArgument(where + ": no joint named '" + f[2] + "'");
      m.offset = Eigen::Vector3d(xyz[0], xyz[1], xyz[2]);
    } else if (f[1] == "vertex" || f[1] == "surface") {
      m.kind = Marker::kSurface;
      std::istringstream targets(f[2]);
      std::string t;
      int c = 0;
      while (targets >> t) {
        if (c == 3) return InvalidArgument(where + ": a surface marker takes at most three vertices");
        Result<int> v = vertex(t);
        if (!v.ok()) return v.status();
        m.vertices[c++] = *v;
      }
      if (c == 0) return InvalidArgument(where + ": no vertex given");
      if (f[1] == "vertex") {
        if (c != 1) return InvalidArgument(where + ": a vertex marker takes one vertex");
        m.barycentric[0] = 1;
      } else {
        for (int k = 0; k < 3; ++k) m.barycentric[k] = k < c ? xyz[k] : 0;
      }
    } else {
      return InvalidArgument(where + ": attach must be joint, vertex or surface, not '" + f[1] + "'");
    }
    seen[m.name] = static_cast<int>(markers.size());
    markers.push_back(m);
  }
  if (markers.empty()) return InvalidArgument(path + ": defines no marker");
  return markers;
}

Result<std::vector<Points3d>> ReadObservations(const std::string& path, const std::vector<Marker>& markers) {
  Result<std::vector<CsvRow>> rows = ReadCsv(path, {"frame", "name", "x", "y", "z"});
  if (!rows.ok()) return rows.status();
  std::map<std::string, int> index;
  for (size_t m = 0; m < markers.size(); ++m) index[markers[m].name] = static_cast<int>(m);
  std::vector<Points3d> frames;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (const CsvRow& row : *rows) {
    const std::string where = path + ":" + std::to_string(row.line);
    Result<double> frame = ParseNumber(row.fields[0], where + " (frame)");
    if (!frame.ok()) return frame.status();
    if (*frame < 0 || *frame != std::floor(*frame) || *frame > 1e6) return InvalidArgument(where + ": frame must be an integer in [0, 1e6]");
    const auto it = index.find(row.fields[1]);
    if (it == index.end()) return InvalidArgument(where + ": marker '" + row.fields[1] + "' is not in the marker set");
    const int f = static_cast<int>(*frame);
    while (static_cast<int>(frames.size()) <= f) frames.push_back(Points3d::Constant(static_cast<int>(markers.size()), 3, nan));
    if (row.fields[2].empty() && row.fields[3].empty() && row.fields[4].empty()) continue;  // missing
    for (int k = 0; k < 3; ++k) {
      Result<double> v = ParseNumber(row.fields[2 + k], where);
      if (!v.ok()) return v.status();
      frames[f](it->second, k) = *v;
    }
  }
  if (frames.empty()) return InvalidArgument(path + ": has no observation");
  return frames;
}

nlohmann::json FrameJson(const PoseFitFrameReport& f, const std::string& source) {
  return {{"source", source}, {"status", PoseFitStatusName(f.status)}, {"observed", f.observed},
          {"rmse", f.rmse}, {"max_error", f.max_error}, {"rmse_relative", f.rmse_relative},
          {"max_error_relative", f.max_error_relative}, {"initial_rmse", f.initial_rmse},
          {"iterations", f.iterations}, {"time_ms", f.time_ms}, {"ceres_termination", f.ceres_termination},
          {"ceres_report", f.ceres_report}};
}

}  // namespace

int RunFitPose(const FitPoseOptions& options) {
  if (Status s = CheckOutputs(options.output, options.report, {options.file, options.markers}); !s.ok()) return Fail(s.message());
  Result<RobustLoss> loss = ParseRobustLoss(options.robust);
  if (!loss.ok()) return Fail(loss.status().message());
  Result<FitModel> model = LoadFitModel(options.file);
  if (!model.ok()) return Fail(model.status().message());
  const Skeleton& skeleton = model->skeleton();
  const int nv = static_cast<int>(model->mesh.rest.rows());

  std::vector<Points3d> frames;
  std::vector<std::string> sources, inputs = {options.file};
  std::vector<Marker> markers;
  if (options.markers.empty()) {
    Result<MeshSequence> seq = LoadFrames(options.frames, nv);
    if (!seq.ok()) return Fail(seq.status().message());
    frames = std::move(seq->frames);
    sources = seq->files;
  } else {
    if (options.frames.size() != 1) return Fail("--frames with --markers names one O.csv file, got " + std::to_string(options.frames.size()));
    const std::string& observations = options.frames[0];
    Result<std::vector<Marker>> m = ReadMarkers(options.markers, skeleton, nv);
    if (!m.ok()) return Fail(m.status().message());
    markers = std::move(*m);
    Result<std::vector<Points3d>> obs = ReadObservations(observations, markers);
    if (!obs.ok()) return Fail(obs.status().message());
    frames = std::move(*obs);
    for (size_t f = 0; f < frames.size(); ++f) sources.push_back(observations + "#" + std::to_string(f));
    inputs.push_back(options.markers);
    std::printf("markers: %zu, %zu frames\n", markers.size(), frames.size());
  }
  inputs.insert(inputs.end(), sources.begin(), sources.end());
  if (Status s = CheckOutputs(options.output, options.report, inputs); !s.ok()) return Fail(s.message());  // an output among the frames

  Result<IkRig> rig = InvalidArgument("");
  PoseFitOptions fit;
  fit.method = options.method == "dqs" ? SkinningMethod::kDqs : SkinningMethod::kLbs;
  fit.loss = *loss;
  fit.backend = *ParseFitBackend(options.backend);  // CLI11 checked the spelling
  fit.window = options.window;
  fit.smoothness_weight = options.smoothness;
  fit.rest_weight = options.rest_weight;
  fit.max_iterations = options.max_iterations;
  fit.threads = options.threads;
  fit.fit_translations = options.fit_translations;
  fit.fit_scale = options.fit_scale;
  if (!options.rig.empty()) {
    rig = ReadIkRig(skeleton, options.rig);
    if (!rig.ok()) return Fail(rig.status().message());
    fit.rig = &*rig;
  }
  ProgressBar bar("fit-pose: frame");
  const int nf = static_cast<int>(frames.size());
  fit.progress = [&](const PoseFitProgress& p) {
    bar.Update(p.frames_done, nf, "iteration " + std::to_string(p.iteration));
    return true;
  };
  // The character as the file shows it at rest: its meshes' default morph weights applied.
  const FitCharacter character{&skeleton, &model->mesh.rest, &model->mesh.weights, model->mesh.morph_targets,
                               model->mesh.morph_weights};
  Result<PoseFitter> fitter = markers.empty() ? PoseFitter::CreateForMesh(character, fit)
                                              : PoseFitter::CreateForMarkers(character, markers, fit);
  if (!fitter.ok()) return Fail(options.file + ": " + fitter.status().message());
  std::vector<Pose> poses;
  PoseFitReport report;
  if (Status s = fitter->Fit(frames, &poses, &report); !s.ok()) return Fail(s.message());
  bar.Update(nf, nf, "done");

  for (int f = 0; f < nf; ++f) {
    const PoseFitFrameReport& r = report.frames[f];
    std::printf("frame %d: %s, rmse %.3g (%.3g of the diagonal), max %.3g, %d iterations, %.2f ms%s%s\n", f,
                PoseFitStatusName(r.status), r.rmse, r.rmse_relative, r.max_error, r.iterations, r.time_ms,
                r.ceres_termination.empty() ? "" : ", ceres ", r.ceres_termination.c_str());
  }
  std::printf("fit-pose: %d frames, %s, worst rmse %.3g of the diagonal, %.1f ms (%s)\n", nf, PoseFitStatusName(report.status),
              report.max_rmse_relative(), report.time_ms, FitBackendName(report.backend));
  if (report.status == PoseFitStatus::kFailed) return Fail(options.file + ": " + report.message);
  if (!report.message.empty()) Warn(report.message);

  std::vector<double> times(nf);
  for (int f = 0; f < nf; ++f) times[f] = f / options.fps;
  Result<Animation> animation = AnimationFromPoses(skeleton, times, poses, "fit-pose");
  if (!animation.ok()) return Fail(options.file + ": " + animation.status().message());
  // The fitted animation goes first (the one `rigsolve pose` plays by default), the file's own follow;
  // a `fit-pose` animation from an earlier run is replaced.
  GltfDocument out = model->doc;
  std::erase_if(out.animations, [](const Animation& a) { return a.name == "fit-pose"; });
  out.animations.insert(out.animations.begin(), std::move(*animation));
  const GltfWriteOptions write = AllInfluencesWriteOptions(out);
  std::vector<Diagnostic> losses;
  if (Status s = WriteGlbOutput(options.output, inputs, out, write, &losses); !s.ok()) {
    return Fail(s.message());
  }
  if (!options.report.empty()) {
    nlohmann::json json = {{"model", options.file}, {"method", options.method}, {"robust", options.robust},
                           {"backend", FitBackendName(report.backend)},
                           {"window", options.window}, {"fps", options.fps}, {"status", PoseFitStatusName(report.status)},
                           {"message", report.message}, {"time_ms", report.time_ms}, {"diagonal", report.diagonal},
                           {"observations", fitter->num_observations()}, {"parameters_per_frame", fitter->num_params()}};
    json["frames"] = nlohmann::json::array();
    for (int f = 0; f < nf; ++f) json["frames"].push_back(FrameJson(report.frames[f], sources[f]));
    json["output_losses"] = LossesJson(losses);
    if (Status s = WriteJsonReport(options.report, inputs, json); !s.ok()) return Fail(s.message());
  }
  return 0;
}

}  // namespace rigsolve::cli
